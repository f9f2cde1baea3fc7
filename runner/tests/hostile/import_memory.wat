;; Imports its memory from the host (`forbidden-import`).
(module
  (import "env" "memory" (memory 1))
  (export "memory" (memory 0))
  (func (export "_start"))
)
