# dsd-bench's LIBERO-style Object (10 tasks, 50 fixed initial states each), as a vla-eval benchmark.
# pip install 'dsd-bench[vla-eval]'; then a policy behind vla-eval's model-server protocol, for example
#   dsd-bench serve --protocol vla-eval --suite libero-object --policy scripted --port 8000
#   (or bridging a policy that `dsd-bench serve --suite libero-object --port 8100` serves: --policy ws://127.0.0.1:8100)
#   vla-eval run --config examples/vla-eval/libero-object.yaml
# Episode e of task t plays as `dsd-bench run --seed SEED` plays it (same seed, same initial state).
server:
  url: "ws://localhost:8000"
  timeout: 120
output_dir: "./results/vla-eval/libero-object"
render: cpu   # dsd-bench's envs render headless on either backend (MUJOCO_GL, default egl)
benchmarks:
  - benchmark: "dsd_bench.interop.vla_eval:LIBEROStyleBenchmark"
    name: "dsd-bench-libero-object"
    episodes_per_task: 50
    params:
      suite: object
      seed: 0
