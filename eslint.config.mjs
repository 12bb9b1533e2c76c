// ESLint for every JavaScript file in the repository (CTest Lint.JavaScript, run by CI): the
// viewer (browser ES modules), the browser tests and the Node tools. ESLint's recommended rules,
// plus a few that keep the code as the rest of it is written.
import js from '@eslint/js';
import globals from 'globals';

const house = {
    eqeqeq: ['error', 'always', { null: 'ignore' }],
    'no-var': 'error',
    'prefer-const': ['error', { destructuring: 'all' }],
    'no-unused-vars': ['error', { args: 'none', caughtErrors: 'none' }],
    // node:test's before/after hooks are imported where locals of those names read best.
    'no-shadow': ['error', { allow: ['before', 'after'] }],
    'no-implicit-globals': 'error',
};

export default [
    { ignores: ['build/**', 'build-*/**', 'node_modules/**', 'data/**'] },
    js.configs.recommended,
    {
        files: ['web-client/**/*.js'],
        languageOptions: { ecmaVersion: 2023, sourceType: 'module', globals: globals.browser },
        rules: house,
    },
    {
        files: ['**/*.mjs'],
        languageOptions: {
            ecmaVersion: 2023,
            sourceType: 'module',
            // Tests also run code in the page (page.evaluate), which sees the browser's globals.
            globals: { ...globals.node, ...globals.browser },
        },
        rules: house,
    },
];
