"""The `pfs-drake` command line, its output folders and figures."""
