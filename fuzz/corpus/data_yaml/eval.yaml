path: .
test: images
names: [a, b, c]
coarse_names: [x, y]
fine_names: [a, b, c]
idmap: {0: 0, 1: 1, 2: 1}
