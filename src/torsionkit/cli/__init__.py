"""The command line: ``torsionkit <verb>``, each verb parse → call the API → print."""
