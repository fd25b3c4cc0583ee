"""Mission format: YAML source with locations, guard language, schema and validation."""
