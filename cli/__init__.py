"""The click front end, installed as ``hapnet.cli`` (the console script ``hapnet``)."""
