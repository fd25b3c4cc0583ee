# expect: {dir}/invalid_extends_escape.yaml:2:10 extends: '../../missions/library/paper.yaml' must be a relative path inside {dir}
extends: ../../missions/library/paper.yaml
name: escape
