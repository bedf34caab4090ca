expert: {capacity: 30000}
