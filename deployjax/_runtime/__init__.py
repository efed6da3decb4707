"""How programs are compiled, kept and run: the program store, JAX's persistent cache, equinox's check mode, multi-process runs."""
