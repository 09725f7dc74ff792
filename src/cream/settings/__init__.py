"""The settings layer: each command's composed config checked once and turned into small frozen settings."""
