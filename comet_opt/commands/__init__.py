"""Sub-commands of the ``comet-opt`` command line, one module each.

A command module defines ``NAME`` (the sub-command), ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Heavy imports stay inside ``run`` so that
``comet-opt --help`` is fast. Input errors are raised as :class:`UsageError` (or any
``ValueError`` naming the field); the entry point prints them as one line and exits 2.
"""


from comet_opt.core.errors import UsageError

__all__ = ["UsageError"]
