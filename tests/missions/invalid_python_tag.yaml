# expect: {dir}/invalid_python_tag.yaml:3:6 doc: YAML tag '!!python/object/apply:os.system' is not allowed; missions hold plain data
extends: base.yaml
doc: !!python/object/apply:os.system ["touch /tmp/esm-pwned"]
