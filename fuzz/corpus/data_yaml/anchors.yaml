base: &n [a, b]
names: *n
train: ~
