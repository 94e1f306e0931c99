"""What every room of ``agents`` shares and that depends on nothing but ``maglev_env``: the error classes of
the command line's one boundary (``errors``), checked output paths and atomic writes (``files``), the shared
defaults (``defaults``), the parsing of comma-separated speeds and vehicles (``parsing``) and, re-exported
from ``maglev_env.tasks`` where they are defined, the tasks and an episode's seed (``tasks``, ``seeds``)."""
