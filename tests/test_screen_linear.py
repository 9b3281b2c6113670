"""The screen's linear stage: variants of one engine share its harmonics per speed."""

import numpy as np

from torsionkit.linear.orders import engine_harmonics, order_response
from torsionkit.linear.sweep import linear_sweep
from torsionkit.studies import runner
from torsionkit.studies.study import fast_settings, load_variant, read_study, resolve
from torsionkit.toolkit.modelfile import resolve_model_path
from torsionkit.toolkit.operating_points import operating_point


def test_variants_of_one_engine_share_its_harmonics_and_keep_their_order_responses():
    study, folder = read_study("compact-fwd-study")
    study = fast_settings(study).model_copy(update={"operating_points": ("drive-3",)})
    drafts, shared = [], {}
    for v in study.variant:
        ref = resolve(v.model, folder)
        draft = runner._draft(v, load_variant(ref, v.overrides, v.name))
        runner._linear(study, draft, resolve_model_path(ref).parent, lambda text: None, shared)
        drafts.append((draft, ref))
    assert len(drafts) == 2
    assert drafts[0][0].model.engine == drafts[1][0].model.engine
    (harmonics,) = shared.values()  # one engine at one torque: one set of harmonics
    speeds = drafts[1][0].orders["drive-3"].speeds
    assert sorted(harmonics.done) == sorted(float(s) for s in speeds)  # each speed once
    # the second variant's response as the order response computes it on its own
    draft, ref = drafts[1]
    point = operating_point("drive-3")
    alone = order_response(
        linear_sweep(draft.model, point.gear, point.engine_torque, speeds, study.mounts),
        engine_harmonics(draft.model, resolve_model_path(ref).parent, None, point.engine_torque),
        None,
        list(draft.orders["drive-3"].outputs),
    )
    assert np.array_equal(alone.response, draft.orders["drive-3"].response)  # the same numbers
