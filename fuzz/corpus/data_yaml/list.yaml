path: ds
train: images/train
val: [images/val, list.txt]
names: [person, car]
