;; Declares a shared memory (`invalid-module`: threads refused).
(module
  (memory (export "memory") 1 1 shared)
  (func (export "_start"))
)
