"""The ``deployjax`` command line: argument parsing, one function per command, output files."""
