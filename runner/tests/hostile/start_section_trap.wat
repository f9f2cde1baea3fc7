;; Traps in the start section (`trap`).
(module
  (memory (export "memory") 1)
  (func $boot unreachable)
  (start $boot)
  (func (export "_start"))
)
