"""The pure core: scattering, energy accounting, codecs. No clocks, sockets or files."""
