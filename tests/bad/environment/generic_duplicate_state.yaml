# expect: duplicate key 'q0' in states (first given at line 4, column 3)
# at: 10:3 q0
states:
  q0:
    actions:
      a: {q1: 1}
  q1:
    actions:
      a: {q1: 1}
  q0:
    actions:
      a: {q0: 1}
initial: q0
