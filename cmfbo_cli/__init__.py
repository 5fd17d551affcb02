"""The ``cmfbo`` command line, above both the library (``optuna_cmfbo``) and ``objectives``.

``python -m cmfbo_cli`` is the same as ``cmfbo``; :mod:`cmfbo_cli.main` dispatches to one module
per subcommand.
"""
