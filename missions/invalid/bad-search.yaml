name: bad-search
grid: {size: [40, 40]}
start: [20, 0]
hotspots: []
search: {unlisted_expected: -1, confidence: 1.0, certainty: 0.9}
vehicles: {count: 2}
