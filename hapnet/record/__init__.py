"""MCAP logs: topics and schemas and the recorder (pure), the sink (I/O), the reader for replay."""
