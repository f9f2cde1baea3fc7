;; Exports no `memory` (`missing-export`).
(module
  (memory 1)
  (func (export "_start"))
)
