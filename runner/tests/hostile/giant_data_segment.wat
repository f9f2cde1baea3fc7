;; One giant data segment at 128 MiB: it needs a memory past the limit (`memory-limit`).
(module
  (memory (export "memory") 2050)
  (data (i32.const 134217728) "giant")
  (func (export "_start"))
)
