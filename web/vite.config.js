import { defineConfig } from 'vite';

// The page is served by `polylight view` from web/dist (same origin as its WebSocket).
export default defineConfig({
  base: './',
  build: { outDir: 'dist', emptyOutDir: true, chunkSizeWarningLimit: 1024 },
});
