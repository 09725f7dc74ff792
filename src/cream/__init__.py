"""cream: condensed real-time monocular depth by knowledge transfer."""
