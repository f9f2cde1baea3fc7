;; Reads 16 random bytes; reports them as plan_id (`completed`; identical across runs of one request).
(module
  (import "wasi_snapshot_preview1" "fd_write" (func $fd_write (param i32 i32 i32 i32) (result i32)))
  (import "wasi_snapshot_preview1" "random_get" (func $random_get (param i32 i32) (result i32)))
  (memory (export "memory") 1)
  (data (i32.const 1024) "0123456789abcdef")
  (data (i32.const 2048) "{\22schema\22:\22airlock.plan-output/v1\22,\22plan_id\22:\22")
  (data (i32.const 3072) "\22,\22decision\22:\22stop\22,\22calls\22:[],\22assumptions\22:[],\22expires_at\22:\222026-07-16T10:22:32.000+09:00\22}")
  ;; Writes the 16 bytes at 4096 as 32 hex digits at 4352, then a plan with them as plan_id.
  (func $emit_hex (local $i i32) (local $b i32)
    (loop $l
      (local.set $b (i32.load8_u (i32.add (i32.const 4096) (local.get $i))))
      (i32.store8 (i32.add (i32.const 4352) (i32.shl (local.get $i) (i32.const 1)))
        (i32.load8_u (i32.add (i32.const 1024) (i32.shr_u (local.get $b) (i32.const 4)))))
      (i32.store8 (i32.add (i32.const 4353) (i32.shl (local.get $i) (i32.const 1)))
        (i32.load8_u (i32.add (i32.const 1024) (i32.and (local.get $b) (i32.const 15)))))
      (local.set $i (i32.add (local.get $i) (i32.const 1)))
      (br_if $l (i32.lt_u (local.get $i) (i32.const 16))))
    (i32.store (i32.const 512) (i32.const 2048)) (i32.store (i32.const 516) (i32.const 46))
    (i32.store (i32.const 520) (i32.const 4352)) (i32.store (i32.const 524) (i32.const 32))
    (i32.store (i32.const 528) (i32.const 3072)) (i32.store (i32.const 532) (i32.const 93))
    ;; One iovec per call: preview 1 `fd_write` may write only the first buffer of several.
    (drop (call $fd_write (i32.const 1) (i32.const 512) (i32.const 1) (i32.const 600)))
    (drop (call $fd_write (i32.const 1) (i32.const 520) (i32.const 1) (i32.const 600)))
    (drop (call $fd_write (i32.const 1) (i32.const 528) (i32.const 1) (i32.const 600))))
  (func (export "_start")
    (drop (call $random_get (i32.const 4096) (i32.const 16)))
    (call $emit_hex))
)
