// The studies panel's pure pieces, without a browser: DICOM person names and dates shown readably,
// the age at the study, the patient header's text, and the series a launch link opens.

import assert from 'node:assert/strict';
import { describe, it } from 'node:test';

import { ageAt, bestSeries, formatDicomDate, formatPersonName, patientHeader } from '../../web-client/js/studies.js';

describe('Patient header and launch-link helpers', () => {
    it('shows DICOM person names readably', () => {
        assert.equal(formatPersonName('Doe^Jane'), 'Doe, Jane');
        assert.equal(formatPersonName('Doe^Jane^Mary^Dr^PhD'), 'Doe, Dr Jane Mary, PhD');
        assert.equal(formatPersonName('Doe'), 'Doe');
        assert.equal(formatPersonName('^Jane'), 'Jane');
        assert.equal(formatPersonName('Yamada^Tarou=山田^太郎=やまだ^たろう'), 'Yamada, Tarou');
        assert.equal(formatPersonName(''), '');
        assert.equal(formatPersonName(undefined), '');
    });

    it('gives the age at the study in years, months or days', () => {
        assert.equal(ageAt('19700312', '20240131'), '53 y');
        assert.equal(ageAt('19700131', '20240131'), '54 y');
        assert.equal(ageAt('20230601', '20240131'), '7 mo');
        assert.equal(ageAt('20240120', '20240131'), '11 d');
        assert.equal(ageAt('20220131', '20240130'), '23 mo');
        assert.equal(ageAt('', '20240131'), '');
        assert.equal(ageAt('20250101', '20240131'), '', 'born after the study');
        assert.equal(ageAt('1970', '20240131'), '');
    });

    it('writes the header line, or nothing without DICOM fields', () => {
        const h = patientHeader({
            patientName: 'Doe^Jane', patientId: 'SURLENS-TEST-0001', patientSex: 'F',
            patientBirthDate: '19700312', studyDate: '20240131',
        });
        assert.equal(h.text, 'Doe, Jane · ID SURLENS-TEST-0001 · F 53 y · Study 2024-01-31');
        assert.equal(patientHeader(undefined), null);
        assert.equal(patientHeader({ studyInstanceUid: '1.2.3' }), null, 'an unauthenticated view: no fields');
        assert.equal(formatDicomDate('20240131'), '2024-01-31');
        assert.equal(formatDicomDate('2024'), '2024');
    });

    it('opens the largest image series of a study', () => {
        const s = [
            { seriesInstanceUid: '1', modality: 'MR', instances: '24' },
            { seriesInstanceUid: '2', modality: 'SR', instances: '400' },
            { seriesInstanceUid: '3', modality: 'MR', instances: '40' },
        ];
        assert.equal(bestSeries(s).seriesInstanceUid, '3');
        assert.equal(bestSeries([...s, { seriesInstanceUid: '4', modality: 'RTDOSE', instances: '90' }])
            .seriesInstanceUid, '3', 'never an RT dose grid first');
        assert.equal(bestSeries([s[1]]).seriesInstanceUid, '2', 'nothing else: the SR');
        assert.equal(bestSeries([]), null);
    });
});
