"""Command line: thin argparse wrappers over library calls."""
