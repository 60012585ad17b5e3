"""The ``evalkit`` commands, one module each: ``add_parser(subparsers)`` declares it, ``main(args)`` runs it and
returns the exit status (0 done, 1 a gate or cell failed, 2 bad input, named in the message). The top of the layers:
a command may import any package below it and nothing imports a command but :mod:`evalkit.cli`."""
