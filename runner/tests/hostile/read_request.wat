;; Reads the whole request from stdin, then writes a valid plan (`completed`).
(module
  (import "wasi_snapshot_preview1" "fd_write" (func $fd_write (param i32 i32 i32 i32) (result i32)))
  (import "wasi_snapshot_preview1" "fd_read" (func $fd_read (param i32 i32 i32 i32) (result i32)))
  (memory (export "memory") 2)
  (data (i32.const 1024) "{\22schema\22:\22airlock.plan-output/v1\22,\22plan_id\22:\22ok\22,\22decision\22:\22stop\22,\22calls\22:[],\22assumptions\22:[],\22expires_at\22:\222026-07-16T10:22:32.000+09:00\22}")
  (func $emit
    (i32.store (i32.const 16) (i32.const 1024))
    (i32.store (i32.const 20) (i32.const 141))
    (drop (call $fd_write (i32.const 1) (i32.const 16) (i32.const 1) (i32.const 24))))
  (func (export "_start")
    (i32.store (i32.const 48) (i32.const 65536)) (i32.store (i32.const 52) (i32.const 65536))
    (loop $l
      (drop (call $fd_read (i32.const 0) (i32.const 48) (i32.const 1) (i32.const 56)))
      (br_if $l (i32.ne (i32.load (i32.const 56)) (i32.const 0))))
    (call $emit))
)
