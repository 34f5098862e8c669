"""The scenario format.

``spec``: YAML -> typed, validated dataclasses; ``config``: the generic converter.
"""
