"""What users run: the command line (:mod:`rehabarm.apps.cli`), the demo and the dashboard's
server (:mod:`rehabarm.apps.server`)."""
