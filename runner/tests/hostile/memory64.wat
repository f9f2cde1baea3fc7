;; Declares a 64-bit memory (`invalid-module`: memory64 refused).
(module
  (memory (export "memory") i64 1)
  (func (export "_start"))
)
