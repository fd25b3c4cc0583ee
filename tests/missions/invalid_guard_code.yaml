# expect: {dir}/invalid_guard_code.yaml:4:16 criteria.evil.when: names starting with '_' are not allowed: '__import__' in guard '__import__('os').system('touch /tmp/esm-pwned') == 0'
extends: base.yaml
criteria:
  evil: {when: "__import__('os').system('touch /tmp/esm-pwned') == 0"}
