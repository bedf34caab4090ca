expert: {capacity: 100000000}
