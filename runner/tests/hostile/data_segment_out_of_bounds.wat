;; A data segment past the end of its one-page memory (`trap` at instantiation).
(module
  (memory (export "memory") 1)
  (data (i32.const 65530) "0123456789")
  (func (export "_start"))
)
