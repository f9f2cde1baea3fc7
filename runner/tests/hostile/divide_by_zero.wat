;; Integer divide by zero (`trap`).
(module
  (memory (export "memory") 1)
  (global $zero (mut i32) (i32.const 0))
  (func (export "_start") (drop (i32.div_u (i32.const 7) (global.get $zero))))
)
