"""The live view without DDS: a Foxglove WebSocket server and a page for any browser, fed slot by
slot by the ``viz`` node."""
