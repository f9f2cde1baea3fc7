;; Imports `env::anything` (`forbidden-import`).
(module
  (import "env" "anything" (func))
  (memory (export "memory") 1)
  (func (export "_start"))
)
