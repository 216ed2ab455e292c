# trained (500160 env steps, validation success 0.99):
st2orl train --algo dsrnn --scenario simple --out runs/dsrnn_simple --force
# evaluated on test cases 0-499:
st2orl evaluate --policy dsrnn --scenario simple --episodes 500 --json policy/checkpoints/dsrnn_simple.eval.json
