%YAML 1.2
---
expert: &e {tau: 3}
features: {differenced: !!bool true}
