"""The shell: the only code that reads clocks, opens sockets, runs threads and handles signals."""
