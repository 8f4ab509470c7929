train: a
val: b
names:
  0: person
  1: car
  2: mug
