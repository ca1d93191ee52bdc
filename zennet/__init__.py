"""zennet transport layer (Zenoh sessions, codec, delay lines). It knows nothing of control."""
