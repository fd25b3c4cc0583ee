# expect: {dir}/invalid_zero_length.yaml:3:27 tethers.short.length: must be greater than zero, got '0 cm'
extends: base.yaml
tethers: {short: {length: 0 cm}}
