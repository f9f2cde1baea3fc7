;; The smallest guest: an empty `_start` (`invalid-output`: no plan). Used by the benchmark.
(module
  (memory (export "memory") 1)
  (func (export "_start"))
)
