# expect: {dir}/invalid_syntax.yaml:4:1 YAML syntax error: expected ',' or ']', but got '<stream end>' (while parsing a flow sequence at line 3, column 7)
extends: base.yaml
name: [unclosed
