"""Compiled hot paths (C built with gcc on first use), each with a numpy reference."""
