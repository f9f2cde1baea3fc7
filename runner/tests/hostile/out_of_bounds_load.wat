;; Loads past the end of memory (`trap`).
(module
  (memory (export "memory") 1)
  (func (export "_start") (drop (i32.load (i32.const 0xfffffff0))))
)
