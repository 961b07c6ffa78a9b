"""The live web map: a server on the flight's event loop, its frames, tiles and static page."""
