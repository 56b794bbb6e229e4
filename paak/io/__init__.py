"""Readers for user files: animation clips and scenes."""
