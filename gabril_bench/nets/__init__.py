"""Networks shared by all methods: encoder, decoder, policy head, gaze map from activations."""
