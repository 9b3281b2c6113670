"""Wording of messages: the indefinite article before a noun named at run time.

Messages name quantity kinds, component types and file kinds that are only known when they are
raised (``unit 'kg' is not an angular speed``, ``an isolator cannot connect a node to itself``);
:func:`with_article` puts ``a`` or ``an`` before them by the sound the noun starts with. Engine
speeds in messages are in rpm (:func:`speed_text`, :func:`speeds_in_rpm`).
"""

from __future__ import annotations

import math
import re

_VOWEL_SOUND_LETTERS = frozenset("aefhilmnorsx")
"""Letters whose spoken name starts with a vowel sound (``an FRF``, ``an MDF file``)."""

_CONSONANT_SOUND_PREFIXES = ("uni", "use", "usu", "uti", "eu", "one", "once")
"""Word starts spelled with a vowel but spoken with a consonant (``a unit``, ``a one-way``)."""


def with_article(noun: str) -> str:
    """Return ``noun`` preceded by ``a`` or ``an``.

    Parameters
    ----------
    noun : str
        A noun or noun phrase (``"angular speed"``, ``"torque"``, ``"isolator"``, ``"frf"``).

    Returns
    -------
    str
        ``"an angular speed"``, ``"a torque"``, ``"an isolator"``, ``"an frf"``: an initialism
        (a word without vowels, or in capitals) is read letter by letter.
    """
    word = noun.split(maxsplit=1)[0] if noun.strip() else ""
    lower = word.lower()
    if not lower:
        return f"a {noun}"
    initialism = (len(word) > 1 and word.isupper()) or not any(c in "aeiouy" for c in lower)
    if initialism:
        vowel_sound = lower[0] in _VOWEL_SOUND_LETTERS
    else:
        vowel_sound = lower[0] in "aeiou" and not lower.startswith(_CONSONANT_SOUND_PREFIXES)
    return f"{'an' if vowel_sound else 'a'} {noun}"


RPM = math.pi / 30
"""One revolution per minute. [rad/s]"""

_PARAMETER = re.compile(r"\bp = ([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)")


def speed_text(speed: float) -> str:
    """Return an engine speed [rad/s] as messages print it: ``"1372 rpm"`` (0.1 rpm below 100)."""
    rpm = speed / RPM
    return f"{rpm:.1f} rpm" if abs(rpm) < 100 else f"{rpm:.0f} rpm"


def speeds_in_rpm(messages: list[str]) -> list[str]:
    """Return messages of a continuation in engine speed with its parameter ``p = <rad/s>`` in rpm.

    Parameters
    ----------
    messages : list of str
        Messages such as ``"p = 262.097, step 2.50e-02: rejected"``, the parameter an engine
        speed [rad/s].

    Returns
    -------
    list of str
        ``"2503 rpm, step 2.50e-02: rejected"``.
    """
    return [_PARAMETER.sub(lambda m: speed_text(float(m.group(1))), text) for text in messages]
